# The policy server: follows the learner and serves what its job needs
# (--slot job, the default): the trained π_nom of a nominal job, swapped in
# as it trains; the victim of an adversary job and the frozen attacker of a
# defence job, which the learner reads from the files the job names.
# Actors reach it as nudge-policy-server:50052.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: nudge-policy-server
  namespace: nudge
  labels: &labels
    app.kubernetes.io/name: nudge-policy-server
    app.kubernetes.io/component: policy-server
    app.kubernetes.io/part-of: nudge
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: nudge-policy-server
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
      terminationGracePeriodSeconds: 30
      # Beside the learner: the store and victims claims are ReadWriteOnce
      # (one node). With ReadWriteMany claims this can go.
      affinity:
        podAffinity:
          requiredDuringSchedulingIgnoredDuringExecution:
            - labelSelector:
                matchLabels:
                  app.kubernetes.io/name: nudge-learner
              topologyKey: kubernetes.io/hostname
      containers:
        - name: policy-server
          image: nudge:0.1.0
          imagePullPolicy: IfNotPresent
          args:
            - policy-server
            - --follow-learner=https://nudge-learner:50051
            - --tls-ca=/ca/ca.pem
            - --listen=0.0.0.0:50052
            - --metrics-listen=0.0.0.0:9090
            - --tls-cert=/tls/tls.crt
            - --tls-key=/tls/tls.key
            - --token-file=/token/admin
            - --role-token=actor=/token/actor
            - --role-token=evaluation-client=/token/evaluation-client
            - --role-token=observer=/token/observer
            # What it shows the learner it follows: the policy-server role.
            - --learner-token-file=/token/policy-server
          ports:
            - name: grpc
              containerPort: 50052
            - name: metrics
              containerPort: 9090
          startupProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50052", "--tls-ca", "/ca/ca.pem"]
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50052", "--tls-ca", "/ca/ca.pem"]
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              cpu: "2"
              memory: 1Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tls
              mountPath: /tls
              readOnly: true
            - name: token
              mountPath: /token
              readOnly: true
            - name: ca
              mountPath: /ca
              readOnly: true
            - name: store
              mountPath: /data
              readOnly: true
            - name: victims
              mountPath: /victims
              readOnly: true
      volumes:
        - name: store
          persistentVolumeClaim:
            claimName: nudge-store
            readOnly: true
        - name: victims
          persistentVolumeClaim:
            claimName: nudge-victims
            readOnly: true
        - name: tls
          secret:
            secretName: nudge-policy-server-tls
        # Every role's token: the server admits each for its role's calls.
        - name: token
          secret:
            secretName: nudge-tokens
        - name: ca
          configMap:
            name: nudge-ca
---
apiVersion: v1
kind: Service
metadata:
  name: nudge-policy-server
  namespace: nudge
  labels:
    app.kubernetes.io/name: nudge-policy-server
    app.kubernetes.io/part-of: nudge
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: nudge-policy-server
  ports:
    - name: grpc
      port: 50052
      targetPort: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
