# The actors: scale by hand (`kubectl -n nudge scale deploy/nudge-actor
# --replicas=8`); no autoscaler on CPU, which an actor always fills. Each
# pod's name is its actor id (downward API), and the learner assigns each
# id its own seed.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: nudge-actor
  namespace: nudge
  labels: &labels
    app.kubernetes.io/name: nudge-actor
    app.kubernetes.io/component: actor
    app.kubernetes.io/part-of: nudge
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: nudge-actor
  template:
    metadata:
      labels: *labels
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 65532
        runAsGroup: 65532
        seccompProfile:
          type: RuntimeDefault
      terminationGracePeriodSeconds: 20
      containers:
        - name: actor
          image: nudge:0.1.0
          imagePullPolicy: IfNotPresent
          args:
            - actor
            - --learner=https://nudge-learner:50051
            - --policy-server=https://nudge-policy-server:50052
            - --envs=8
            - --metrics-listen=0.0.0.0:9090
            - --tls-ca=/ca/ca.pem
            - --token-file=/token/token
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
          ports:
            - name: metrics
              containerPort: 9090
          # Ready while connected to its servers; live while its process
          # answers (a lost learner is retried, not a reason to restart).
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics
            periodSeconds: 5
          livenessProbe:
            httpGet:
              path: /livez
              port: metrics
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "1"
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: token
              mountPath: /token
              readOnly: true
            - name: ca
              mountPath: /ca
              readOnly: true
      volumes:
        # The actor role's token only.
        - name: token
          secret:
            secretName: nudge-tokens
            items:
              - key: actor
                path: token
        - name: ca
          configMap:
            name: nudge-ca
