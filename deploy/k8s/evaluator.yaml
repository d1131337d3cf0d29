# The evaluator: the paper's attack protocol on request
# (`nudge eval remote --server https://nudge-evaluator:50053 ...`). Its
# runs folder is the learner's store, read-only (`run:nominal`,
# `run:nominal@20`), and it may read checkpoints in the victims volume
# (`path:/victims/NAME.safetensors`).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: nudge-evaluator
  namespace: nudge
  labels: &labels
    app.kubernetes.io/name: nudge-evaluator
    app.kubernetes.io/component: evaluator
    app.kubernetes.io/part-of: nudge
spec:
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: nudge-evaluator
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
        - name: evaluator
          image: nudge:0.1.0
          imagePullPolicy: IfNotPresent
          args:
            - evaluator
            - --listen=0.0.0.0:50053
            - --runs=/data/runs
            - --allow-path=/victims
            - --metrics-listen=0.0.0.0:9090
            - --tls-cert=/tls/tls.crt
            - --tls-key=/tls/tls.key
            - --token-file=/token/admin
            - --role-token=evaluation-client=/token/evaluation-client
            - --role-token=observer=/token/observer
          ports:
            - name: grpc
              containerPort: 50053
            - name: metrics
              containerPort: 9090
          startupProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50053", "--tls-ca", "/ca/ca.pem"]
            periodSeconds: 2
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /readyz
              port: metrics
            periodSeconds: 5
          livenessProbe:
            exec:
              command: ["/nudge", "health", "--server", "https://127.0.0.1:50053", "--tls-ca", "/ca/ca.pem"]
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
        - name: tls
          secret:
            secretName: nudge-evaluator-tls
        # Every role's token: the server admits each for its role's calls.
        - name: token
          secret:
            secretName: nudge-tokens
        - name: ca
          configMap:
            name: nudge-ca
        - name: store
          persistentVolumeClaim:
            claimName: nudge-store
            readOnly: true
        - name: victims
          persistentVolumeClaim:
            claimName: nudge-victims
            readOnly: true
---
apiVersion: v1
kind: Service
metadata:
  name: nudge-evaluator
  namespace: nudge
  labels:
    app.kubernetes.io/name: nudge-evaluator
    app.kubernetes.io/part-of: nudge
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: nudge-evaluator
  ports:
    - name: grpc
      port: 50053
      targetPort: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
